"""Data synthesis: rigid and deformable example generators, their object and validation models, and the
on-disk dataset format with its derived-example cache and training stream."""
