from ._SetModelState import *
