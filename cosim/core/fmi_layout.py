"""The layout of a plant's compiled side: the three flat arrays of ``Plant.fmi_arrays`` and the
result codes of the compiled exchange.

:mod:`cosim.core.plant` builds the arrays from a port map; :mod:`cosim.core.fmi_compiled`
(``fmi_exchange``, ``fmi_record``) and the master's compiled loop (:mod:`cosim.core.loop`) read
them. A module of its own, below both, so that neither imports the other for these numbers.

A plant's compiled side is three flat arrays, so that numba's dispatcher types them as fast as any
array: ``ints`` (int64) holds the FMU's fmi2SetReal, fmi2DoStep and fmi2GetReal addresses and its
instance, the signal counts, which channels have a scale and offset, and the record row's index of
each recorded output; ``vrs`` (uint32) the value references of the inputs, afferents and recorded
outputs; ``floats`` (float64) per channel its buffer, scale and offset, then the record row
(``RECORDED_OUTPUT_NAMES`` order, NaN where the map maps none).
"""

FI_SET_REAL, FI_DO_STEP, FI_GET_REAL, FI_INSTANCE = 0, 1, 2, 3
FI_N_INPUTS, FI_N_AFFERENTS, FI_N_RECORDED = 4, 5, 6
FI_AFFINE = 7            # + 0, 1, 2: inputs, afferents, recorded outputs have a scale or offset
FI_RECORD_INDEX = 10     # n_recorded entries

# Exchange result codes of fmi_exchange and fmi_record: 0 done; otherwise the failing call plus
# its fmi2Status (Plant.raise_exchange_error turns a code into the PlantError of that failure).
SET_REAL_FAILED, DO_STEP_FAILED, GET_REAL_FAILED, NON_FINITE_AFFERENTS = 10, 20, 30, 40
