"""The 74-unit firing-rate network of Verduzco-Flores & De Schutter (2022).

Knows nothing of FMI or of the plant: it takes afferent values and returns motoneuron outputs.

    from brain import load_config, Network, ConfigError
    net = Network(load_config("spinal"), seed=1)
    alpha = net.step_block(afferents)   # once per 10 ms exchange

``Network`` is imported when first used (PEP 562): reading and validating a configuration
(``load_config``) does not import numba and the compiled kernel (0.3 s), which a study's main
process, whose workers simulate, never needs.
"""
from .config import BrainConfig, ConfigError, load_config

__all__ = ["BrainConfig", "ConfigError", "Network", "load_config"]


def __getattr__(name: str):
    if name == "Network":
        from .network import Network

        return Network
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
