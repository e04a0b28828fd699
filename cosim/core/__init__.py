"""The co-simulation core (docs/cosim.md): the master loop (``loop``, ``experiment.run_trial``),
the plant adapter over the FMU (``plant``) and its port maps (``portmap``), the protocols
(``protocols``), the results file and checkpoints (``record``, ``checkpoint``, ``jsonsafe``) and
the metrics of a run (``metrics``). Nothing is imported here, so ``cosim`` stays light."""
