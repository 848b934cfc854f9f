"""Entry point of the sandboxed xacro expansion
(:func:`~ioext_pin.platforms.xacro_files.child_main`)."""

from ioext_pin.platforms.xacro_files import child_main

if __name__ == "__main__":
    child_main()
