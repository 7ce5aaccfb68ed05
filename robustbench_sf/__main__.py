"""`python -m robustbench_sf` is `sfbench`."""
from robustbench_sf.cli import main

if __name__ == "__main__":
    main()
