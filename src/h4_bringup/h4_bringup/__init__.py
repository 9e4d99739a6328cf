"""Start-up of the H4 node graph: node processes, the stand-alone launcher."""
