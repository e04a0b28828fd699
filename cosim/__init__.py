"""The co-simulation master: the only package that knows both the plant FMU and the brain."""
