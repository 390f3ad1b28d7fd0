"""Interpolate weights: python wise.py OUT.pt ALPHA A.pt B.pt -> (1-ALPHA) A + ALPHA B; A widened with zero clearance
columns where B has them (network.with_clearance); the json copied from B."""
import sys, shutil, torch
from pathlib import Path
out, alpha, a, b = Path(sys.argv[1]), float(sys.argv[2]), sys.argv[3], sys.argv[4]
A = torch.load(a, weights_only=True)["state_dict"]; B = torch.load(b, weights_only=True)["state_dict"]
k = "trunk.0.weight"
if A[k].shape[1] < B[k].shape[1]:
    A[k] = torch.cat([A[k], torch.zeros(A[k].shape[0], B[k].shape[1] - A[k].shape[1])], 1)
mix = {n: ((1 - alpha) * A[n].double() + alpha * B[n].double()).to(B[n].dtype) if B[n].is_floating_point() else B[n] for n in B}
torch.save({"state_dict": mix}, out)
shutil.copy(Path(b).with_suffix(".json"), out.with_suffix(".json"))
print("wrote", out)
