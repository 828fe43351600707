"""Array-to-tuple conversions of the parameter vector P and the switch vector I.

The kernel hands P and I to the laws as tuples: values that the stores into the workspace cannot
alias, so LLVM keeps them in registers and hoists every parameter read out of the time loop
(with arrays each read is repeated after every store). Numba has no built-in conversion and
cannot cache generated code, so this file is written out; ``tests/test_kernel.py`` checks it
against the layout.
"""

from ehss import _layout as L
from ehss._jit import inline_law

NP_TUPLE = 104
NI_TUPLE = 32
assert L.NP == NP_TUPLE and L.NI == NI_TUPLE, "regenerate ehss/simulation/_tuples.py"


@inline_law
def params_tuple(a):
    """P as an NP-tuple."""
    return (
        a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10], a[11], a[12], a[13],
        a[14], a[15], a[16], a[17], a[18], a[19], a[20], a[21], a[22], a[23], a[24], a[25], a[26],
        a[27], a[28], a[29], a[30], a[31], a[32], a[33], a[34], a[35], a[36], a[37], a[38], a[39],
        a[40], a[41], a[42], a[43], a[44], a[45], a[46], a[47], a[48], a[49], a[50], a[51], a[52],
        a[53], a[54], a[55], a[56], a[57], a[58], a[59], a[60], a[61], a[62], a[63], a[64], a[65],
        a[66], a[67], a[68], a[69], a[70], a[71], a[72], a[73], a[74], a[75], a[76], a[77], a[78],
        a[79], a[80], a[81], a[82], a[83], a[84], a[85], a[86], a[87], a[88], a[89], a[90], a[91],
        a[92], a[93], a[94], a[95], a[96], a[97], a[98], a[99], a[100], a[101], a[102], a[103],
    )


@inline_law
def switches_tuple(a):
    """I as an NI-tuple."""
    return (
        a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10], a[11], a[12], a[13],
        a[14], a[15], a[16], a[17], a[18], a[19], a[20], a[21], a[22], a[23], a[24], a[25], a[26],
        a[27], a[28], a[29], a[30], a[31],
    )
