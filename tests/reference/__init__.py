"""Reference formulations the tests pin the compiled kernels against (numpy forms
and forms no production module uses)."""
