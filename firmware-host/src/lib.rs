//! Device-side code for graspdb: sans-IO protocol codecs, serial drivers, pseudo-terminal
//! emulators and the synthetic reach-to-grasp motion model that drives them.
//!
//! ```no_run
//! use firmware_host::codec::Codec;
//! use firmware_host::liberty::codec::{Event, Units, DRIVER_ITEMS};
//! use firmware_host::liberty::driver::LibertyDriver;
//! use firmware_host::liberty::emulator::{EmulatorConfig, LibertyEmulator};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let emu = LibertyEmulator::spawn(EmulatorConfig::default())?;
//! let mut drv = LibertyDriver::open(&emu.port_path().to_string_lossy(), 115_200)?;
//! println!("{}", drv.who_am_i()?);
//! drv.configure(Units::Centimetres, &DRIVER_ITEMS)?;
//! drv.start_continuous()?;
//! let mut buf = [0u8; 4096];
//! let n = drv.read_available(&mut buf)?;
//! drv.decoder_mut().push(&buf[..n]);
//! while let Some(ev) = drv.decoder_mut().next_event() {
//!     if let Event::Record(rec) = ev {
//!         println!("station {} at {:?} cm", rec.station, rec.position);
//!     }
//! }
//! drv.stop()?;
//! # Ok(())
//! # }
//! ```

pub mod camera;
pub mod codec;
pub mod emu;
pub mod forceboard;
pub mod glove5dt;
pub mod liberty;
pub mod link;
pub mod motion;
pub mod tobii;
