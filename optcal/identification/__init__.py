"""The identification problem: parameters, the noise-weighted stacked regression, identifiability, the datum, sessions, observability."""
