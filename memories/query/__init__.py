"""Query engine: narrative selection, the JSON query language, SPARQL."""
