/* Processor-in-the-loop image for QEMU mps2-an500 (Cortex-M7), docs/pil.md.
 * Memory map of the board model (QEMU hw/arm/mps2.c, AN500; checked with `info mtree`):
 *   0x00000000  ZBT SSRAM1, 4 MiB  -> code, read-only data, the embedded flight blob ("FLASH")
 *   0x20000000  ZBT SSRAM2/3, 4 MiB -> .data, .bss, stack ("RAM")
 * The stack is a fixed-size region so that the RAM footprint includes it and its high-water
 * mark can be measured (pil_main.cpp paints it). */
ENTRY(Reset_Handler)

MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}

PIL_STACK_SIZE = DEFINED(PIL_STACK_SIZE) ? PIL_STACK_SIZE : 0x8000;

SECTIONS
{
  .isr_vector : { KEEP(*(.isr_vector)) } > FLASH

  .text :
  {
    *(.text*)
    KEEP(*(.init)) KEEP(*(.fini))
    *(.rodata*)
    . = ALIGN(4);
  } > FLASH

  .ARM.extab : { *(.ARM.extab* .gnu.linkonce.armextab.*) } > FLASH
  .ARM.exidx : { __exidx_start = .; *(.ARM.exidx* .gnu.linkonce.armexidx.*) __exidx_end = .; } > FLASH

  .preinit_array : { PROVIDE_HIDDEN(__preinit_array_start = .); KEEP(*(.preinit_array*)) PROVIDE_HIDDEN(__preinit_array_end = .); } > FLASH
  .init_array : { PROVIDE_HIDDEN(__init_array_start = .); KEEP(*(SORT(.init_array.*))) KEEP(*(.init_array*)) PROVIDE_HIDDEN(__init_array_end = .); } > FLASH
  .fini_array : { PROVIDE_HIDDEN(__fini_array_start = .); KEEP(*(SORT(.fini_array.*))) KEEP(*(.fini_array*)) PROVIDE_HIDDEN(__fini_array_end = .); } > FLASH

  _sidata = LOADADDR(.data);
  .data : ALIGN(8)
  {
    _sdata = .;
    *(.data*)
    . = ALIGN(8);
    _edata = .;
  } > RAM AT > FLASH

  .bss (NOLOAD) : ALIGN(8)
  {
    _sbss = .;
    *(.bss*)
    *(COMMON)
    . = ALIGN(8);
    _ebss = .;
  } > RAM

  /* newlib's _sbrk (librdimon) grows the heap from `end`; the flight core never allocates, the
   * heap is only for newlib's stdio buffers. */
  .heap (NOLOAD) : ALIGN(8)
  {
    end = .;
    PROVIDE(_end = .);
    . += 0x2000;
    _heap_limit = .;
  } > RAM

  .stack (NOLOAD) : ALIGN(8)
  {
    _sstack = .;
    . += PIL_STACK_SIZE;
    _estack = .;
  } > RAM
}
