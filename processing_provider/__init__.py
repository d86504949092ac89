"""The ``egsm`` QGIS Processing provider: one thin algorithm per ``alg_*.py`` over ``egsm.core``."""
