"""Mode 1 (planted feet) balance: per-frame quantities, QP pieces, the QP, params."""
