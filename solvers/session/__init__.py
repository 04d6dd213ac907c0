"""Sessions (model, validation, atomic files) and exports."""
