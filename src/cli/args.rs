//! Options shared by several commands: reading SEG-Y, the bricks' codec, occlusion's boundary,
//! an intensity interval.

use clap::{Args, ValueEnum};

use seisocc::segy::{Domain, DuplicatePolicy, Endian, GeometryOptions, ReadOptions, SampleFormat};

fn parse_format(s: &str) -> Result<SampleFormat, String> {
    s.parse::<i64>()
        .ok()
        .and_then(SampleFormat::from_code)
        .ok_or_else(|| format!("'{s}' is not a SEG-Y sample format code (1-12, 15, 16)"))
}

#[derive(Clone, Copy, ValueEnum)]
pub enum EndianArg {
    Auto,
    Big,
    Little,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum DuplicatesArg {
    Error,
    First,
    Last,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum DomainArg {
    /// Two-way time in ms (the sample interval field in µs).
    Time,
    /// Depth in metres (the sample interval field in mm): drawn in metres, not through a
    /// time z-scale.
    Depth,
}

/// How to read a SEG-Y file.
#[derive(Args, Clone)]
pub struct SegyReadArgs {
    /// Trace header byte (1-based) of the 4-byte inline number.
    #[arg(long, default_value_t = 189, value_name = "BYTE")]
    pub iline_byte: usize,
    /// Trace header byte (1-based) of the 4-byte crossline number.
    #[arg(long, default_value_t = 193, value_name = "BYTE")]
    pub xline_byte: usize,
    /// Trace header byte (1-based) of the 4-byte offset.
    #[arg(long, default_value_t = 37, value_name = "BYTE")]
    pub offset_byte: usize,
    /// In a pre-stack file, read only the traces of this offset.
    #[arg(long, value_name = "VALUE", allow_negative_numbers = true)]
    pub offset: Option<i32>,
    /// Which of two traces at the same inline/crossline to keep (default: refuse the file).
    #[arg(long, value_enum, default_value_t = DuplicatesArg::Error)]
    pub duplicates: DuplicatesArg,
    /// Read the traces as one line in file order, ignoring inline/crossline numbers.
    #[arg(long)]
    pub unstructured: bool,
    /// What the samples measure: SEG-Y files do not say.
    #[arg(long, value_enum, default_value_t = DomainArg::Time)]
    pub domain: DomainArg,
    /// Byte order (detected by default).
    #[arg(long, value_enum, default_value_t = EndianArg::Auto)]
    pub endian: EndianArg,
    /// Sample format code to use instead of the binary header's (for example 1 for files that
    /// declare format 4 but hold IBM floats).
    #[arg(long, value_name = "CODE", value_parser = parse_format)]
    pub sample_format: Option<SampleFormat>,
    /// Read with positioned reads instead of a memory map (also: SEISOCC_NO_MMAP=1).
    #[arg(long)]
    pub no_mmap: bool,
}

impl SegyReadArgs {
    pub fn read_options(&self) -> ReadOptions {
        let mut o = ReadOptions::default();
        o.endian = match self.endian {
            EndianArg::Auto => None,
            EndianArg::Big => Some(Endian::Big),
            EndianArg::Little => Some(Endian::Little),
        };
        o.format = self.sample_format;
        if self.no_mmap {
            o.mmap = false;
        }
        o
    }

    pub fn geometry_options(&self) -> GeometryOptions {
        GeometryOptions {
            iline_byte: self.iline_byte,
            xline_byte: self.xline_byte,
            offset_byte: self.offset_byte,
            duplicates: match self.duplicates {
                DuplicatesArg::Error => DuplicatePolicy::Error,
                DuplicatesArg::First => DuplicatePolicy::First,
                DuplicatesArg::Last => DuplicatePolicy::Last,
            },
            offset: self.offset,
            unstructured: self.unstructured,
            domain: match self.domain {
                DomainArg::Time => Domain::Time,
                DomainArg::Depth => Domain::Depth,
            },
        }
    }
}

/// How bricks are compressed (every command that writes a volume).
#[derive(Args, Clone)]
pub struct CodecArgs {
    /// zstd level of the bricks: negative levels are zstd's fast ones (literals stay
    /// Huffman-coded); 1 to 22 search harder for repeats, which shuffled seismic floats have few
    /// of, so they compress much more slowly than the default for bricks barely smaller.
    #[arg(long, default_value_t = bricks::DEFAULT_ZSTD_LEVEL, allow_negative_numbers = true,
          value_parser = clap::value_parser!(i32).range(*bricks::ZSTD_LEVELS.start() as i64..=*bricks::ZSTD_LEVELS.end() as i64))]
    pub zstd_level: i32,
    /// Do not byte-shuffle bricks before zstd (the `numcodecs.shuffle` codec): for readers
    /// without it, at the cost of larger and slower-to-write float bricks.
    #[arg(long)]
    pub no_shuffle: bool,
}

impl CodecArgs {
    pub fn codec(&self) -> bricks::BrickCodec {
        bricks::BrickCodec {
            shuffle: !self.no_shuffle,
            zstd_level: self.zstd_level,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
pub enum BoundaryArg {
    /// Outside counts as 0; divide by the full mask weight (the thesis, OpenVDB).
    Zero,
    /// Divide by the weight of the valid voxels.
    Normalized,
}

impl From<BoundaryArg> for seisocc::occlusion::BoundaryMode {
    fn from(b: BoundaryArg) -> Self {
        match b {
            BoundaryArg::Zero => seisocc::occlusion::BoundaryMode::Zero,
            BoundaryArg::Normalized => seisocc::occlusion::BoundaryMode::Normalized,
        }
    }
}

/// `LO:HI`, an interval of normalised intensity with 0 <= LO < HI <= 1.
pub fn parse_interval(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(':')
        .ok_or_else(|| format!("{s}: expected LO:HI"))?;
    let (a, b) = (
        a.trim().parse::<f64>().map_err(|e| format!("{s}: {e}"))?,
        b.trim().parse::<f64>().map_err(|e| format!("{s}: {e}"))?,
    );
    if !(0.0..=1.0).contains(&a) || !(0.0..=1.0).contains(&b) || a >= b {
        return Err(format!("{s}: needs 0 <= LO < HI <= 1"));
    }
    Ok((a, b))
}

/// Where a store on S3-compatible object storage is served (commands that take a store's URL).
#[derive(Args, Clone, Default)]
pub struct RemoteArgs {
    /// The S3 server for s3:// URLs (an S3-compatible server's http(s)://HOST:PORT); default
    /// AWS_ENDPOINT_URL, else AWS itself. Credentials come from AWS_ACCESS_KEY_ID and
    /// AWS_SECRET_ACCESS_KEY or AWS_PROFILE, the region from AWS_REGION.
    #[arg(long, value_name = "URL")]
    pub endpoint: Option<String>,
}

impl RemoteArgs {
    /// The store at `store` (a path or URL); a URL that cannot be reached is bad input.
    pub fn open(&self, store: &std::path::Path) -> anyhow::Result<seisocc::store::working::Target> {
        seisocc::store::working::Target::open(store, self.endpoint.as_deref())
            .map_err(|e| super::run::BadInput(e.to_string()).into())
    }
}

/// Refuses a store's URL where a command works on stores on disk only, saying what does take
/// one (`instead`).
pub fn local_only(store: &std::path::Path, instead: &str) -> anyhow::Result<()> {
    match seisocc::store::remote::Location::parse(&store.to_string_lossy()) {
        Ok(seisocc::store::remote::Location::Local(_)) => Ok(()),
        Ok(_) => Err(super::run::BadInput(format!(
            "{}: this command works on a store on disk; {instead}",
            store.display()
        ))
        .into()),
        Err(e) => Err(super::run::BadInput(e.to_string()).into()),
    }
}
