// Stand-in for hideakitai/ArxTypeTraits in the offline supply (tools/pio.sh):
// the firmware never includes it (see library.json). A build that does has
// changed what it depends on and needs the real library from the registry.
#pragma once
#error "ArxTypeTraits stand-in (tools/pio/arxtypetraits): the firmware does not use ArxTypeTraits; build with the PlatformIO registry's hideakitai/ArxTypeTraits@0.3.1"
