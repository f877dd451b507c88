"""The C++ example systems, for the NMPC: their nominal dynamics are compiled in C++ for the
automatic-differentiation scalars that gpmpc.NmpcController (Ipopt) needs, which dynamics
written in Python do not have (docs/python.md). Available when gpmpc was built with Ipopt
and the examples; otherwise importing a system's module raises ImportError.

    from gpmpc.examples import vanderpol
"""
