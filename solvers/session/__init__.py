"""Sessions (model, paths and hashes, validation, results, atomic files) and exports."""
