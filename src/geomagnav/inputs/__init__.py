"""What a learned policy sees: the navigator's own features and its field estimator, per input kind."""
