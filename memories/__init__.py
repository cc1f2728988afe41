"""robomemory memories."""
