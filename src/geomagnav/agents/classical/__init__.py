"""Classical navigators: MPSC (gradient-based) and DE (differential-evolution search)."""
