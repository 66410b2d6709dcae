"""Suite-wide settings."""
import os

# The suite checks results, not speed: every function runs in CasADi's virtual machine, so that a cold
# cache never adds minutes of compiling the robot. tests/test_compiled.py sets its own policy and cache
# and checks the compiled functions against the VM. Export TRIPEDAL_COMPILE=auto to run the suite compiled.
os.environ.setdefault("TRIPEDAL_COMPILE", "0")
