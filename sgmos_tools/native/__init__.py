"""What every compiled kernel needs: numba configured once (jit) and the checks that guard native code's inputs
(guards): C-contiguous arrays of the right dtype and shape, never NaN-driven indices."""
