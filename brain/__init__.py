"""The 74-unit firing-rate network of Verduzco-Flores & De Schutter (2022).

Knows nothing of FMI or of the plant: it takes afferent values and returns motoneuron outputs.

    from brain import load_config, Network, ConfigError
    net = Network(load_config("spinal"), seed=1)
    alpha = net.step_block(afferents)   # once per 10 ms exchange
"""
from .config import BrainConfig, ConfigError, load_config
from .network import Network

__all__ = ["BrainConfig", "ConfigError", "Network", "load_config"]
