"""cubecorr flight side: the typed onboard API over the C++ core ``flight._core``.

Everything here is what would fly: element conversions, Gauss variational equations, secular J2
rates and the mean/osculating mapping. SI units (m, s, rad) throughout. Bad input raises
:class:`flight.errors.InputError` (a ``ValueError``) whose message names the field and its range.
"""

from flight import _core
from flight.errors import InputError

__all__ = ["InputError", "_core"]
__version__ = "0.1.0"
