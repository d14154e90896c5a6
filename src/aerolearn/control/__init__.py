"""Controllers: cascaded PID (baseline), NMPC (incl. cascade), FLC / FLC-I / SL-FLC."""
