"""Estimators: they read one parameter registry and consume an ObservationSet."""
