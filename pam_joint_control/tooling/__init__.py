"""Tools the layers above call before they run.

Compiling the kernels, generating the reference tables of docs/.
"""
