"""Training the heatmap network: :mod:`.data` (batches, object split), :mod:`.trainer` (the loop),
:mod:`.metrics_log`, :mod:`.model_card` (loss plot, model card, export). The command line is
:mod:`contact_net.train`."""
