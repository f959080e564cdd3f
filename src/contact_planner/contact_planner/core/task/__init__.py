"""The task level, ROS-free: a natural-language instruction and the perceived objects → sub-tasks with sparse
object waypoints (rigid, articulated) or point targets (rope, cloth).

- :mod:`.model` — the decomposition as pydantic models, and its JSON schema (what a language model must answer);
- :mod:`.lexicon` — words: synonyms, verbs, directions, quantities;
- :mod:`.scene` — the scene summary a backend sees: objects with id, label, pose, box, parts;
- :mod:`.articulation` — hinge and slide of doors and drawers, inferred from the parts' boxes;
- :mod:`.shapes` — letter shapes for the rope, fold stages for the cloth;
- :mod:`.validation` — semantic checks of any decomposition (known objects, unit quaternions, workspace, steps);
- :mod:`.rules` — the offline, deterministic backend;
- :mod:`.llm` and :mod:`.cache` — any OpenAI-compatible chat-completions endpoint, with a record/replay cache;
- :mod:`.backend` — the backend protocol and the decomposer that picks one (and falls back).
"""
