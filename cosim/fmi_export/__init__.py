"""The brain as an FMI 2.0 Co-Simulation FMU (docs/brain_fmu.md): the pythonfmu slave class
(``slave``), the exporter and SSP writer behind ``cosim export-brain`` (``exporter``) and the
closed loop under libcosim next to our own master (``libcosim_run``). Nothing is imported here."""
