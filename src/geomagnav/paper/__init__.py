"""The paper's reproduction and release: its protocols and figures, the report, shipping models."""
