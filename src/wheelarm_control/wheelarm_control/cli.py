"""The `wheelarm` command."""
import sys

def main(argv=None) -> int:
    print("wheelarm")
    return 0

if __name__ == "__main__":
    sys.exit(main())
