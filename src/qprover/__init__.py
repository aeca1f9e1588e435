"""qprover: model-based control of skid-steering rovers on soft soil."""
