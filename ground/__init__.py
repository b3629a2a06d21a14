"""cubecorr ground side: scenarios, the truth-model simulation, campaigns, training and the CLI.

Ground code uses :mod:`flight` (never the reverse).
"""

__version__ = "0.1.0"
