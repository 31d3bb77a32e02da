"""The model's definition: configurations, parameters, the spring curve, the effect catalogue
and the compiled equations of motion. Imports nothing else of ``model``."""
