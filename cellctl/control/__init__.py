"""Control laws and trajectory streaming (servo; PBVS/IBVS live beside it)."""
