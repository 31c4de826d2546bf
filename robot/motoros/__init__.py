"""Client of Yaskawa's MotoROS (simple-message protocol over TCP) for the FS100."""
