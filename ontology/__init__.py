"""robomemory ontology."""
