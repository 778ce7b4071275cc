"""Per-view annotation: labels, posed part boxes and joints of one rendered view, from an object and its taxonomy."""
