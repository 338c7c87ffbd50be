"""Tools the layers above call before they run: compiling the kernels, generating the reference
tables of docs/.
"""
