"""The offline study: the fast simulator, the paper's sweep, metrics (Eq. 16–19), run files, figures, tables."""
