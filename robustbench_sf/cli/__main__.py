"""python -m robustbench_sf.cli"""
from robustbench_sf.cli import main

main()
