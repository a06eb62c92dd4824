"""Artificial-potential-field path planning (the eCAS paper, sections 3.3-3.4)."""
