"""The planar arm with 6 Hill muscles, spindles and Golgi tendon organs, as an FMI 2.0 CS FMU (C99)."""
