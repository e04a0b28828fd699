"""The 74-unit firing-rate network of Verduzco-Flores & De Schutter (2022).

Knows nothing of FMI or of the plant: it takes afferent values and returns motoneuron outputs.
"""
