"""handover_drake: human-like robot-to-human object handovers on Drake.

A globally stable pose dynamical system (a Gaussian-mixture regression learned
by stable GMR: EM + SDP gains, or by SEDS) drives the giver's hand toward the
receiver's current hand; a wrist load estimate along gravity decides when to let go.
"""

__version__ = "0.1.0"
