"""fingergait: staged analysis of grasp and in-hand manipulation studies, with CPG fitting and
dm_control validation.  ``pipeline`` holds the analysis of human recordings, ``sim`` the
CPG networks and simulations; this package ties them into one command line."""
