from ._ModelState import *
