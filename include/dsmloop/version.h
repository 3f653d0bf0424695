#pragma once
#define DSMLOOP_VERSION_STRING "0.1.0"
