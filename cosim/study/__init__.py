"""The study that runs the paper (docs/paper.md): ``sweep`` (independent trials as Dask tasks),
``paper`` (``cosim paper``: every trial, mass change, direction field and ablation, then
``report.md``), ``paper_figures`` (Figs. 5-9), ``direction_fields`` (the isolated cord's fields),
``trial_analysis`` (the per-trial analyses run in the workers) and ``configs`` (the paper's
numbering of the configurations, shared by the report and its figures). Nothing is imported
here."""
