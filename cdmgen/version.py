"""The version of cdmgen, in one leaf module.

The package (:data:`cdmgen.__version__`), the manifest and the banner of every generated file
read it from here: a stage module that imported it from the package itself would import the
package's face, and through it every stage, in a circle.
"""

__version__ = "0.1.0"
