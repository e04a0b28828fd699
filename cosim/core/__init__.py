"""The co-simulation core (docs/cosim.md, docs/architecture.md): the trial's specification
(``trial_spec.TrialSpec``) and simulation (``simulation.simulate_trial``) and how a trial is set up
(``trial_setup``), the master loop (``loop``), the plant adapter over the FMU (``plant``,
``fmi_compiled``, ``fmi_layout``) and its port maps (``portmap``), the protocols (``protocols``),
the results file and checkpoints (``record``, ``checkpoint``, ``jsonsafe``) and the metrics of a run
(``metrics``). It imports nothing of ``cosim.study``, ``cosim.views`` or the command line
(tests/test_layers.py). Nothing is imported here, so ``cosim`` stays light."""
